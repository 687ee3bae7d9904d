"""Physics of acoustic emission in sheared granular media (numpy/scipy only).

Modules
-------
contact
    Hertz and Mindlin contacts, collisions.
structures
    Grain structures (tetrahedron, force chain): M, K = HᵀK_cH, damping, modes.
response
    Frequency response functions (modal and direct) and responses to force histories.
excitation
    Force histories: half-sine collision pulse, 1/f² friction fluctuations.
fbm
    Annealed, strain-controlled fiber-bundle model and its renewal-theory predictions.
attenuation
    Shear plane, sensor geometry, spherical spreading, detection cone and threshold.

Everything here is in SI units, takes randomness only from an explicit
``numpy.random.Generator`` and touches no files, ObsPy objects or plots.
"""
