"""Sphere covers and surface samples of capsules (numpy, run once when a Robot is built)."""

from __future__ import annotations

import numpy as np


def capsule_spheres(link, p0, p1, radius, excess):
    """Cover each capsule with spheres of radius r + excess along its axis.

    Two neighbouring spheres of radius R at spacing s cover the capsule's cylinder of radius r
    iff (s/2)^2 + r^2 <= R^2, so s = 2 sqrt(R^2 - r^2); the end spheres sit on the axis end
    points and cover the hemispherical caps since R >= r.
    Returns (link (S,), centres (S, 3), radii (S,)).
    """
    out_link, out_c, out_r = [], [], []
    for k, a, b, r in zip(link, p0, p1, radius):
        big = r + excess
        spacing = 2.0 * np.sqrt(big**2 - r**2)
        length = np.linalg.norm(b - a)
        n = int(np.ceil(length / spacing)) + 1 if length > 0 else 1
        for t in np.linspace(0.0, 1.0, n) if n > 1 else [0.0]:
            out_link.append(k)
            out_c.append(a + t * (b - a))
            out_r.append(big)
    return np.array(out_link, np.int32), np.array(out_c), np.array(out_r)


def _inside_capsule(points, a, b, r, tol=1e-9):
    ab = b - a
    denom = max(float(ab @ ab), 1e-12)
    t = np.clip((points - a) @ ab / denom, 0.0, 1.0)
    closest = a + t[:, None] * ab
    return np.linalg.norm(points - closest, axis=1) < r - tol


def capsule_surface(link, p0, p1, radius, spacing):
    """Points on each capsule surface at about `spacing`, with outward normals.

    Points buried inside another capsule of the same (rigid) link are dropped, so the samples
    lie on the link's outer surface. Returns (link (P,), points (P, 3), normals (P, 3)).
    """
    out_link, out_p, out_n = [], [], []
    for i, (k, a, b, r) in enumerate(zip(link, p0, p1, radius)):
        axis = b - a
        length = np.linalg.norm(axis)
        w = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
        u = np.cross(w, [1.0, 0.0, 0.0])
        if np.linalg.norm(u) < 1e-6:
            u = np.cross(w, [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(w, u)
        n_around = max(8, int(np.ceil(2 * np.pi * r / spacing)))
        phis = np.arange(n_around) * 2 * np.pi / n_around
        pts, nrm = [], []
        n_along = max(1, int(np.ceil(length / spacing)))
        for s in (np.arange(n_along) + 0.5) / n_along:
            for phi in phis:
                d = np.cos(phi) * u + np.sin(phi) * v
                pts.append(a + s * axis + r * d)
                nrm.append(d)
        n_lat = max(2, int(np.ceil(0.5 * np.pi * r / spacing)))
        for sign, centre in ((-1.0, a), (1.0, b)):
            for j in range(n_lat):
                theta = (j + 0.5) / n_lat * 0.5 * np.pi  # polar angle from the cap's pole
                ring = max(1, int(np.ceil(2 * np.pi * r * np.sin(theta) / spacing)))
                for m in range(ring):
                    phi = 2 * np.pi * m / ring
                    d = (np.cos(theta) * sign * w
                         + np.sin(theta) * (np.cos(phi) * u + np.sin(phi) * v))
                    pts.append(centre + r * d)
                    nrm.append(d)
        pts, nrm = np.array(pts), np.array(nrm)
        keep = np.ones(len(pts), bool)
        for j, (k2, a2, b2, r2) in enumerate(zip(link, p0, p1, radius)):
            if j != i and k2 == k:
                keep &= ~_inside_capsule(pts, a2, b2, r2)
        out_link.extend([k] * int(keep.sum()))
        out_p.append(pts[keep])
        out_n.append(nrm[keep])
    return np.array(out_link, np.int32), np.concatenate(out_p), np.concatenate(out_n)
