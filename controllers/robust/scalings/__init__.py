"""D and G scalings of the D-K and D-G-K iterations: layouts, fits, scaled plants."""
