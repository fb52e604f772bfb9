"""Datasets and recordings: TDCB reader/writer, synthetic renderer, bag I/O."""
