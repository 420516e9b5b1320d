"""The built-in synthetic THÖR-MAGNI-Act warehouse: behaviours, scenario presets, generator.

Entry points: :func:`thor_sim.synthetic.generator.generate_dataset` /
:func:`~thor_sim.synthetic.generator.write_dataset` (``thor-sim data generate``) and
:func:`thor_sim.synthetic.calibration.calibration_table`.
"""
