"""The shared core that every FMU ships and every tool uses.

- :mod:`bogie_core.errors`: the one error hierarchy;
- :mod:`bogie_core.names`: the domain names (wheelsets, bogies, lever slots, floor points, the vehicle's input
  order, the joint-B codes);
- :mod:`bogie_core.contracts`: the FMU interface contracts (the single source of every modelDescription);
- :mod:`bogie_core.checks`: small shared validators that return every problem found;
- :mod:`bogie_core.slave_kit`: the one kit of the Fmi2Slave classes (the only core module importing pythonfmu).

The core imports nothing of ours and, apart from :mod:`~bogie_core.slave_kit`, nothing outside the standard
library.
"""
