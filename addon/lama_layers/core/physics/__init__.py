"""The physics of Lama Layers, defined once: ``formulas`` over the ``ops`` interface, run on numpy
(``reference``), emitted as OSL (``oslgen``) and as node math (``lama_layers.blender.nodemath``)."""
