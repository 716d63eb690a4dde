"""The thesis's analyses on the vehicle model: steady curving, the kinematic transition, stability, ride and
ride comfort (ISO 2631), with their plots. Pure numpy/scipy/matplotlib: no FMI tools."""
