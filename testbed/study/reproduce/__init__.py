"""The one-command reproduction: its options, its stages and the pipeline that runs them."""
