"""A mission's results in the formats other tools open: MCAP (ROS 2), E57, a described archive.

`source` reads a mission (from the server's storage or a `vantage explore` folder) into one
plain record; the writers (`mcap_export`, `e57_export`) and the archive's `readme` and
`camera` documents only read that record.
"""
