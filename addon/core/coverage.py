"""Coverage C_t(x, y) of each genre, sampled at the voxel columns of the domain."""
import numpy as np

from . import maps, noise


class CoverageError(ValueError):
    pass


def _procedural(cov, domain, seed, stream):
    """Perlin fBm over x-y, thresholded so that about ``amount`` of the plane is covered."""
    xs, ys = maps.column_centres(domain)
    gx, gy = np.meshgrid(xs / cov.scale_m, ys / cov.scale_m, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 0.37)], axis=1)
    field = noise.fbm_perlin_points(pts, octaves=4, seed=seed, stream=stream).reshape(gx.shape)
    # The threshold comes from a fixed sample of the noise, so it does not depend on the domain.
    ref = np.random.default_rng(12345).uniform(-500.0, 500.0, (4096, 3))
    ref[:, 2] = 0.37
    ref_field = noise.fbm_perlin_points(ref, octaves=4, seed=seed, stream=stream)
    if cov.amount <= 0.0:
        return np.zeros_like(field)
    if cov.amount >= 1.0:
        return np.ones_like(field)
    threshold = np.quantile(ref_field, 1.0 - cov.amount)
    width = max(cov.softness * 0.25, 1e-6)
    t = np.clip((field - threshold) / width + 0.5, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def sample(cov, domain, seed=0, stream=0, warnings=None):
    """Coverage of one genre at voxel columns, shape (nx, ny), float32 in [0, 1].

    Values outside [0, 1] are clamped and reported in ``warnings`` (a list);
    NaN is an error."""
    nx, ny, _ = domain.shape()
    if cov.source == "constant":
        field = np.full((nx, ny), cov.value)
    elif cov.source in ("image", "array"):
        img = maps.read_image(cov.image, cov.channel) if cov.source == "image" else np.asarray(cov.array, float)
        label = cov.image if cov.source == "image" else "array"
        if img.ndim != 2 or img.size == 0:
            raise CoverageError(f"coverage {label}: must be a non-empty 2-D map, got shape {img.shape}")
        if np.isnan(img).any():
            raise CoverageError(f"coverage {label} contains NaN")
        lo, hi = img.min(), img.max()
        if (lo < 0 or hi > 1) and warnings is not None:
            warnings.append(f"coverage {label}: values from {lo:g} to {hi:g} clamped to [0, 1]")
        field = maps.sample_over_domain(np.clip(img, 0.0, 1.0), domain)
    elif cov.source == "procedural":
        field = _procedural(cov, domain, seed, stream)
    else:
        raise CoverageError(f"unknown coverage source {cov.source!r}")
    return np.clip(field, 0.0, 1.0).astype(np.float32)
