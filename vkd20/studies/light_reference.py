"""A converged reference for the model path's light (issue 51), in numpy and written from glTF 2.0's Appendix B,
not from the shaders or their numpy twin (vkd20/textures/ibl.py):

    L(v) = integral over the hemisphere of f(v, l) L_env(l) (n . l) dl      + the punctual lights, exactly

per shaded point, by Monte Carlo: the specular lobe's part of f by sampling half vectors from GGX's D(h) (n . h),
the diffuse part by cosine-weighted directions, each estimate with its standard error, so a comparison can say
how much of a difference is the reference's own. The environment is a function of direction (an analytic
radiance, so no cube or panorama of the reference's own stands between it and the truth).

vkd20's image-based light is not this integral but its real-time approximation: the split sum (the prefiltered
cube read at the mirror direction times a directional-albedo table), nine spherical harmonics for the diffuse,
and Fdez-Agueera's multiple-scattering term, which gives back the energy a single-scattering GGX lobe loses
(Appendix B has none: a rough metal in a white furnace keeps only its directional albedo E(n . v)). `multiple`
adds that energy the way Kulla and Conty's lobe does (f_ms = F_ms (1 - E(mu_o)) (1 - E(mu_i)) / (pi (1 - E_avg)),
F_ms = F_avg^2 E_avg / (1 - F_avg (1 - E_avg)), E from this module's own integrals), so the reference can be the
truth with or without it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Radiance = Callable[[np.ndarray], np.ndarray]      # unit directions (N, 3) -> linear RGB (N, 3)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents orthogonal to each unit normal (N, 3) (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    s = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, s


def brdf_parts(n, v, wi, base, metallic, roughness) -> tuple[np.ndarray, np.ndarray]:
    """Appendix B's f(v, l) as (diffuse part, specular part), arrays of unit vectors (N, 3), base (3,) or (N, 3):
    the dielectric's fresnel_mix (f0 0.04) of Lambert and the GGX lobe, the metal's conductor Fresnel of the lobe,
    mixed by metallic."""
    h = _unit(wi + v)
    n_l, n_v = np.clip(_dot(n, wi), 0, None), np.clip(_dot(n, v), 0, None)
    n_h, v_h = np.clip(_dot(n, h), 0, None), np.clip(_dot(v, h), 0, None)
    a2 = roughness ** 4
    d = a2 / (np.pi * (n_h ** 2 * (a2 - 1) + 1) ** 2)
    denom = n_l * np.sqrt(n_v ** 2 * (1 - a2) + a2) + n_v * np.sqrt(n_l ** 2 * (1 - a2) + a2)
    vis = np.where(denom > 0, 0.5 / np.where(denom > 0, denom, 1.0), 0.0)
    fc = ((1 - v_h) ** 5)[:, None]
    f_dielectric = 0.04 + 0.96 * fc
    f_metal = base + (1 - base) * fc
    lobe = (vis * d)[:, None]
    diffuse = (1 - metallic) * (1 - f_dielectric) * base / np.pi
    specular = lobe * ((1 - metallic) * f_dielectric + metallic * f_metal)
    return diffuse, specular


def _ggx_directions(n, v, alpha, u1, u2) -> tuple[np.ndarray, np.ndarray]:
    """l = reflect(-v, h) for half vectors h drawn from GGX's distribution of normals visible from v (Heitz
    2018), and the pdf of l: G1(v) D(h) / (4 n . v). Far less variance at grazing views than D(h) (n . h)."""
    t, s = _frame(n)
    local = np.stack([_dot(v, t), _dot(v, s), _dot(v, n)], axis=1)
    vh = _unit(local * [alpha, alpha, 1.0])
    lensq = vh[:, 0] ** 2 + vh[:, 1] ** 2
    safe = np.sqrt(np.where(lensq > 0, lensq, 1.0))
    t1 = np.where((lensq > 0)[:, None], np.stack([-vh[:, 1], vh[:, 0], np.zeros_like(lensq)], axis=1) / safe[:, None],
                  [1.0, 0.0, 0.0])
    t2 = np.cross(vh, t1)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    p1, p2 = r * np.cos(phi), r * np.sin(phi)
    mix = 0.5 * (1 + vh[:, 2])
    p2 = (1 - mix) * np.sqrt(np.clip(1 - p1 ** 2, 0, None)) + mix * p2
    nh = p1[:, None] * t1 + p2[:, None] * t2 + np.sqrt(np.clip(1 - p1 ** 2 - p2 ** 2, 0, None))[:, None] * vh
    hl = _unit(nh * [alpha, alpha, 1.0] * [1.0, 1.0, 0.0] + np.clip(nh, 0, None) * [0.0, 0.0, 1.0])
    h = t * hl[:, 0:1] + s * hl[:, 1:2] + n * hl[:, 2:3]
    wi = 2 * _dot(v, h)[:, None] * h - v
    a2 = alpha * alpha
    d = a2 / (np.pi * (hl[:, 2] ** 2 * (a2 - 1) + 1) ** 2)
    n_v = np.clip(local[:, 2], 1e-12, None)
    g1 = 2 * n_v / (n_v + np.sqrt(a2 + (1 - a2) * n_v ** 2))
    return wi, g1 * d / (4 * n_v)


def _cosine_directions(n, u1, u2) -> tuple[np.ndarray, np.ndarray]:
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    t, s = _frame(n)
    z = np.sqrt(np.clip(1 - u1, 0, None))
    wi = t * (r * np.cos(phi))[:, None] + s * (r * np.sin(phi))[:, None] + n * z[:, None]
    return wi, z / np.pi


def environment_light(n: np.ndarray, v: np.ndarray, base, metallic: float, roughness: float, radiance: Radiance,
                      samples: int = 512, seed: int = 0, multiple: bool = False,
                      chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(radiance leaving each point towards v (N, 3), the standard error of its single-scattering part (N, 3))
    under the environment, by `samples` GGX and `samples` cosine directions per point; with `multiple`,
    Kulla-Conty's multiple-scattering lobe added (its directional albedos from directional_albedo, at the same
    roughness)."""
    rng = np.random.default_rng(seed)
    base = np.broadcast_to(np.asarray(base, np.float64), n.shape).copy()
    roughness = max(roughness, 0.01)     # a perfect mirror is the limit: a lobe of alpha 1e-4, below a texel
    alpha = roughness * roughness
    total = np.zeros_like(n)
    squares = np.zeros_like(n)
    for start in range(0, samples, chunk):
        k = min(chunk, samples - start)
        nn, vv = np.repeat(n, k, axis=0), np.repeat(v, k, axis=0)
        bb = np.repeat(base, k, axis=0)
        est = np.zeros_like(nn)
        for draw in (_ggx_directions, _cosine_directions):
            u1, u2 = rng.random(len(nn)), rng.random(len(nn))
            wi, pdf = draw(nn, vv, alpha, u1, u2) if draw is _ggx_directions else draw(nn, u1, u2)
            above = (_dot(nn, wi) > 0) & (pdf > 0)
            diffuse, specular = brdf_parts(nn, vv, wi, bb, metallic, roughness)
            part = specular if draw is _ggx_directions else diffuse
            weight = np.where(above, _dot(nn, wi) / np.where(above, pdf, 1.0), 0.0)[:, None]
            est += part * radiance(_unit(wi)) * weight
        est = est.reshape(len(n), k, 3)
        total += est.sum(axis=1)
        squares += (est ** 2).sum(axis=1)
    mean = total / samples
    stderr = np.sqrt(np.clip(squares / samples - mean ** 2, 0, None) / max(samples - 1, 1))
    if multiple:
        mean = mean + _multiple_scattering(n, v, base, metallic, roughness, radiance, samples, seed)
    return mean, stderr


def directional_albedo(mu: np.ndarray, roughness: float, samples: int = 4096, seed: int = 1) -> np.ndarray:
    """E(mu): the single-scattering GGX lobe's albedo (Fresnel 1) at n . v = mu, by Monte Carlo."""
    mu = np.asarray(mu, np.float64)
    n = np.tile([0.0, 0.0, 1.0], (len(mu), 1))
    v = np.stack([np.sqrt(1 - mu ** 2), np.zeros_like(mu), mu], axis=1)
    white = lambda d: np.ones_like(d)  # noqa: E731
    # a metal of base colour 1 has Fresnel 1: its specular part is the lobe alone
    out, _ = environment_light(n, v, np.ones(3), 1.0, roughness, white, samples, seed)
    return out[:, 0]


def _multiple_scattering(n, v, base, metallic, roughness, radiance, samples, seed) -> np.ndarray:
    """Kulla-Conty's lobe under the environment, by cosine-weighted directions (its own noise is not in the
    stated standard error: the lobe is smooth in l, a few tenths of a per cent of the light at `samples`)."""
    mus = np.linspace(0.0, 1.0, 33)[1:]
    e_table = directional_albedo(mus, roughness, 4096, seed + 7)
    g = e_table * mus
    e_avg = 2 * float(np.sum((g[1:] + g[:-1]) / 2 * np.diff(mus)))     # 2 integral of E(mu) mu
    f0 = (1 - metallic) * 0.04 + metallic * base
    f_avg = f0 + (1 - f0) / 21.0                   # Schlick's Fresnel averaged over the cosine-weighted hemisphere
    # the energy that scatters more than once, coloured by the Fresnel at each bounce (a geometric series)
    f_ms = f_avg * f_avg * e_avg / (1 - f_avg * (1 - e_avg))
    rng = np.random.default_rng(seed + 13)
    e_o = np.interp(np.clip(_dot(n, v), 0, 1), mus, e_table)
    acc = np.zeros_like(n)
    for _ in range(samples):
        wi, _pdf = _cosine_directions(n, rng.random(len(n)), rng.random(len(n)))
        e_i = np.interp(np.clip(_dot(n, wi), 0, 1), mus, e_table)
        # f_ms (n . l) / pdf = F_ms (1 - E_o)(1 - E_i) / (1 - E_avg): the pi cancels the cosine pdf's
        acc += (f_ms * ((1 - e_o) * (1 - e_i) / max(1 - e_avg, 1e-6))[:, None]) * radiance(_unit(wi))
    return acc / samples


def punctual_light(n, v, p, base, metallic, roughness, position, color, intensity: float,
                   range_: float = 0.0) -> np.ndarray:
    """A glTF point light, exactly: f(v, l) E (n . l), E = intensity / d^2 windowed by clamp(1 - (d/range)^4)."""
    d = np.asarray(position, np.float64) - p
    dist = np.linalg.norm(d, axis=1)
    wi = d / dist[:, None]
    window = np.clip(1 - (dist / range_) ** 4, 0, 1) if range_ > 0 else 1.0
    diffuse, specular = brdf_parts(n, v, wi, np.asarray(base, np.float64), metallic, roughness)
    e = intensity * window / dist ** 2 * np.clip(_dot(n, wi), 0, None)
    return (diffuse + specular) * np.asarray(color, np.float64) * e[:, None]


def random_views(count: int, seed: int = 0, min_n_dot_v: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Random unit normals and view directions in front of them (n . v above min_n_dot_v), for checks of the
    shading alone."""
    rng = np.random.default_rng(seed)
    n = _unit(rng.normal(size=(count, 3)))
    v = _unit(rng.normal(size=(count, 3)))
    v[_dot(n, v) < 0] *= -1
    keep = _dot(n, v) > min_n_dot_v
    return n[keep], v[keep]


# ---- the primary rays: the frame's own triangles, through its sidecar's matrices ---------------------------
def pixel_rays(sidecar: dict) -> tuple[np.ndarray, np.ndarray]:
    """World-space origin (the eye) and unit direction of the ray through every pixel centre (H, W, 3)."""
    w, h = sidecar["size"]
    m = sidecar["matrices"]
    pv = np.array(m["projection"]) @ np.array(m["view"]) @ np.array(m["model"])
    inv = np.linalg.inv(pv)
    xs = (np.arange(w) + 0.5) / w * 2 - 1
    ys = (np.arange(h) + 0.5) / h * 2 - 1        # Vulkan NDC: y down, row 0 at the top
    X, Y = np.meshgrid(xs, ys)
    p = np.stack([X, Y, np.full_like(X, 0.5), np.ones_like(X)], axis=-1) @ inv.T
    p = p[..., :3] / p[..., 3:4]     # depth 0.5: in front of the eye with standard or reversed depth, finite or not
    eye = np.linalg.inv(np.array(m["view"]) @ np.array(m["model"]))[:3, 3]
    d = p - eye
    return np.broadcast_to(eye, p.shape).copy(), d / np.linalg.norm(d, axis=-1, keepdims=True)


def raycast(positions: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> dict[str, np.ndarray]:
    """Nearest front-or-back hit of each ray with triangles (3F, 3): face id (-1 = miss), t, barycentrics."""
    tri = positions.reshape(-1, 3, 3)
    shape = origin.shape[:-1]
    o = origin.reshape(-1, 3)
    d = direction.reshape(-1, 3)
    best_t = np.full(len(o), np.inf)
    face = np.full(len(o), -1)
    bary = np.zeros((len(o), 3))
    for f, (a, b, c) in enumerate(tri):       # Moller-Trumbore
        e1, e2 = b - a, c - a
        pvec = np.cross(d, e2)
        det = pvec @ e1
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tvec = o - a
        u = np.sum(tvec * pvec, axis=1) * inv
        qvec = np.cross(tvec, e1)
        v = np.sum(d * qvec, axis=1) * inv
        t = (qvec @ e2) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < best_t)
        best_t = np.where(hit, t, best_t)
        face = np.where(hit, f, face)
        bary[hit] = np.stack([1 - u - v, u, v], axis=1)[hit]
    return {"face": face.reshape(shape), "t": best_t.reshape(shape), "bary": bary.reshape(shape + (3,))}


def interior(face: np.ndarray, radius: int = 1) -> np.ndarray:
    """Pixels whose (2r+1)^2 neighbourhood all hit the same face (away from edges and silhouettes)."""
    ok = face >= 0
    h, w = face.shape
    pad = np.pad(face, radius, constant_values=-2)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            ok &= pad[radius + dy:radius + dy + h, radius + dx:radius + dx + w] == face
    return ok


def surface_points(mesh, sidecar: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The pixels to compare (each with its 3 x 3 neighbourhood on one triangle: a centre on an edge may fall
    either side), and their hit points, unit normals interpolated as the rasteriser does, and view directions."""
    origin, direction = pixel_rays(sidecar)
    hit = raycast(mesh.world_positions(), origin, direction)
    inside = interior(np.where(hit["face"] >= 0, 0, -1), 1)
    normals = mesh.normals.reshape(-1, 3, 3)[hit["face"][inside]]
    n = np.einsum("nk,nkc->nc", hit["bary"][inside], normals)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    p = origin[inside] + direction[inside] * hit["t"][inside][:, None]
    return inside, p, n, -direction[inside]


# ---- analytic environments -------------------------------------------------------------------------------
def sky_ground(sky=(1.0, 1.0, 1.0), ground=(0.0, 0.0, 0.0), width: float = 0.25) -> Radiance:
    """sky above the horizon, ground below, blended smoothly over |y| < width (a cube or panorama holds it)."""
    sky, ground = np.asarray(sky, np.float64), np.asarray(ground, np.float64)

    def radiance(d: np.ndarray) -> np.ndarray:
        t = np.clip((d[..., 1:2] / width + 1) / 2, 0, 1)
        t = t * t * (3 - 2 * t)
        return ground + (sky - ground) * t
    return radiance


def lobe(direction=(0.8, 0.15, 0.58), color=(4.0, 3.0, 2.0), sharpness: float = 6.0,
         ambient=(0.05, 0.06, 0.08)) -> Radiance:
    """A bright spherical-Gaussian lobe off every axis (x, y and z, and x^2 - y^2 at 0.62, all matter) over a dim
    sky."""
    a = _unit(np.asarray(direction, np.float64))
    color, ambient = np.asarray(color, np.float64), np.asarray(ambient, np.float64)

    def radiance(d: np.ndarray) -> np.ndarray:
        return ambient + color * np.exp(sharpness * (d @ a - 1))[..., None]
    return radiance
