"""Terminal tools shared by the studies and the command line: rich progress and tables, and
Ctrl-C handling.  It imports nothing else of sheetsteer."""
