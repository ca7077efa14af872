"""The comparison study of Sec. V: Tables II, IV, V, their statistics and the smoothness runs."""
