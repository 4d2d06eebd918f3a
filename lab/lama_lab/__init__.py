"""The Lama Layers lab: the comparison set and its ground truth, metrics, contact sheets, lookdev
turntables, probes and benchmarks. It imports the add-on (``lama_layers``); the add-on never imports it."""
