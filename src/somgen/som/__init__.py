"""Semantic Occupancy Maps: the container, its HDF5 file format and how SOMs are built."""
