"""Grey-box identification of a rig's parameters from recorded experiments (``heli-mj identify``).

One concept per module:

==================  ===================================================================
module              holds
==================  ===================================================================
``errors``          the typed errors (bad data or a parameter the data cannot fix: exit 2)
``data``            recorded experiments and steady-state points: loading and validation
``parameters``      the parameters to fit, by their ``--set`` names, bounds and scaling
``rollout``         the experiment model: recorded voltages replayed open loop through
                    a plant's own period function
``fit``             output-error minimisation: CMA-ES global start, then least squares
``uncertainty``     confidence intervals from the Jacobian and the identifiability check
``thrust_map``      the benchmark's C1 piecewise voltage-to-thrust map (a pure function)
``static_fit``      that map fitted to steady-state points
``report``          the rig file, the Markdown report and the overlay plot
``job``             the whole job: inputs checked, fit, outputs written atomically
==================  ===================================================================

Docs: ``docs/identify.md``.
"""
