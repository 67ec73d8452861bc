"""Native C builds of the four plant-side FMUs and the ES and fixed-rate adapters.

``codegen`` writes each FMU's ``modelDescription.xml`` (variables copied from the
pythonfmu wrapper) and its C sources (generated tables and data plus the hand-written C
model in ``c/``); ``build_native`` compiles them into validated, reproducible ``.fmu``
archives (``python -m fmus.native.build_native``). Nothing is imported here.
"""
