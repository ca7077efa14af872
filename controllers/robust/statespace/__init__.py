"""State-space hygiene: checks, balancing and reduction, frequency responses."""
