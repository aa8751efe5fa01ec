"""The engines: a scenario run without ROS, one module per machine and coupling.

* :mod:`.recording`: the one recording run loop (bag, chunks, sensors, events, result);
* :mod:`.mc5_direct`: the MC5 in one compiled loop (tight coupling, the reference);
* :mod:`.mc5_lockstep`: the MC5 with the node graph's coupling (equals the graph bit for bit);
* :mod:`.lathe`: the lathe of paper B, tight or with the graph's coupling.
"""
