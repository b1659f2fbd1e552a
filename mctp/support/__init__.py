"""Support code with no domain knowledge: input files, progress, frozen arrays, kernel loading,
process pools."""
