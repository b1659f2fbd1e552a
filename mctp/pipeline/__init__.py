"""The bilevel pipeline: flight data, the upper level with the lower level in its loop, a plan."""
