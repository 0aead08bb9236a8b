"""Rendering of defocused camera images (DESIGN §5).

Public names: :class:`Renderer`, :class:`RenderResult`, :data:`MAX_BLUR_PX` (the blur cap),
:data:`MAX_IMAGE_SIDE_PX` (the largest image side),
:func:`reference_render` (thin-lens aperture-sampled ray tracing, slow, for validation), and
the defocus building blocks :func:`disc_kernel`, :func:`defocus`, :func:`defocus_reference_layered`,
:class:`DefocusOptics`.
"""

from focusnav.sim.render._defocus import (
    DefocusOptics,
    defocus,
    defocus_reference_layered,
    disc_kernel,
    plan_layers,
)
from focusnav.sim.render._reference import reference_render
from focusnav.sim.render._renderer import MAX_BLUR_PX, MAX_IMAGE_SIDE_PX, Renderer, RenderResult

__all__ = [
    "MAX_BLUR_PX",
    "MAX_IMAGE_SIDE_PX",
    "DefocusOptics",
    "RenderResult",
    "Renderer",
    "defocus",
    "defocus_reference_layered",
    "disc_kernel",
    "plan_layers",
    "reference_render",
]
