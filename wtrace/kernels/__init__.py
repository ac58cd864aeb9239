"""Warp kernels (no NumPy-side logic here); ``warm_list`` names what each job compiles."""


def warm_list(job: str) -> list:
    """The kernels a job ("build", "coherence", "render", "shadows", "trace") runs with its default switches."""
    from ..base.limits import WIDE_STACK_SMALL, WIDE_WIDTH
    from . import batch, build, coherence, packets, render, shadow_packets, shadows

    table = {
        "build": lambda: [build.build_kernel, build.gather_boxes_kernel,
                          build.bin_slice_kernel],
        "coherence": lambda: [coherence.coherence_chunk_kernel],
        "render": lambda: [
            render.render_kernel(False),
            render.render_kernel(True),
            render.primary_shadow_rays_kernel,
            packets.camera_kernel(8, True),
            shadow_packets.shadow_kernel(8, True, True),
        ],
        "trace": lambda: [batch.trace_kernel(False), batch.trace_kernel(True),
                          batch.trace_kernel(True, WIDE_WIDTH, WIDE_STACK_SMALL)],
        "shadows": lambda: [render.primary_shadow_rays_kernel, shadows.shadow_kernel("triangle"), shadows.shadow_kernel("leaf")],
    }
    if job not in table:
        raise ValueError(f"unknown job {job!r}; valid: {', '.join(table)}")
    return table[job]()
