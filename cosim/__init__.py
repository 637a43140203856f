"""SUMO co-simulation for Sightline: networks, scenario sampling, the simulation loop, storage and the CLI.

``cosim.session`` is the only module that imports libsumo.
"""
