"""The uncertainty's structure: blocks of Delta, LFTs of uncertain models, covers."""
