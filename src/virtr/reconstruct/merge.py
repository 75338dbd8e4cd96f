"""Merge disconnected SfM components that were georegistered separately (by GPS).

When the photos' overlap breaks (a banked turn, a field with no texture), COLMAP's mapper
returns several models. Each one georegistered to GPS lies in the site frame, so their images
and points can be put in one model. The pieces are *not* jointly bundle-adjusted: their
relative placement is as good as the GPS (metres), while each piece stays internally exact.
"""

from __future__ import annotations


def merge_georegistered(dst, src) -> list[str]:
    """Add ``src``'s images missing from ``dst`` (and their 3D points) to ``dst``, in place.

    Both are ``pycolmap.Reconstruction`` built from the same database (so image and camera ids
    agree) and already in the same (site) frame. A 3D point of ``src`` keeps only its
    observations in the added images and is added when at least two remain.

    Returns:
        The names of the images added.
    """
    import pycolmap

    added_ids = []
    for image_id, im in sorted(src.images.items()):
        if dst.exists_image(image_id) or not im.has_pose:
            continue
        if not dst.exists_camera(im.camera_id):
            dst.add_camera_with_trivial_rig(src.camera(im.camera_id))
        pts = pycolmap.Point2DList([pycolmap.Point2D(p.xy) for p in im.points2D])
        new = pycolmap.Image(name=im.name, points2D=pts, camera_id=im.camera_id, image_id=image_id)
        dst.add_image_with_trivial_frame(new, im.cam_from_world())
        added_ids.append(image_id)
    added = set(added_ids)
    for p in src.points3D.values():
        elems = [e for e in p.track.elements if e.image_id in added]
        if len(elems) < 2:
            continue
        track = pycolmap.Track()
        for e in elems:
            track.add_element(e.image_id, e.point2D_idx)
        dst.add_point3D(p.xyz, track, p.color)
    return [src.image(i).name for i in added_ids]
