"""structcolor precompute: from an AFM scan to diffraction tables (pure NumPy).

The pipeline, one module a step::

    readers/      file -> HeightField (metres, pixel size per axis, mask)
    heightfield   levelling, line offsets, fill
    detect        dominant period and orientation
    filters       band-pass kernels, windows, layer blur
    spectrum      the power-spectrum pipeline (DESIGN.md section 1, steps 1-6)
    colour_tables CIE 1931 x D65 -> non-negative Rec.709 spectral weights
    tables        texture layout, alias table, manifest, atomic write, cache
    brdf          the NumPy reference BRDF (the shader is tested against it)
    slices        BRDF-slice disk images
    synthetic     the embedded egg-sac-like default scan and test gratings

Never imports bpy.
"""

__version__ = "0.1.0"
