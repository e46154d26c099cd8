"""MCAP recording of the readhesion graph: writer, recorder node, recovery, replay."""
