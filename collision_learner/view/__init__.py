"""The live view in Rerun, and where a recording goes."""
