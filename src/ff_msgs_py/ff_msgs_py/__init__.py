"""numpy <-> message helpers, MCAP bag tools and the ff command of the ff suite."""
