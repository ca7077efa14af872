"""The arm's MJCF files as package data (``testbed.arm.assets``); see README.md here."""
