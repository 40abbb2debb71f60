"""heli-mj's rig for other tools: the rig as an FMI 2.0 co-simulation slave.

:mod:`heli_mj.export.rig_slave` is the slave (a :class:`pythonfmu.Fmi2Slave` around one of
heli-mj's plants, built by the run's own builder); :mod:`heli_mj.export.rig_fmu` packs it
into an ``.fmu`` (``heli-mj export-fmu``, ``docs/controllers.md``). It is the other
direction of :mod:`heli_mj.loop.fmu_controller`: there an FMU controls heli-mj's rig,
here another tool's model (Simulink, OpenModelica, any FMI master) closes its own loop
around heli-mj's rig. Both modules import ``pythonfmu`` (the ``fmi`` extra).
"""
