"""Before a run trains: its ``--root`` holds the images its labels were made from (distill.labels.tree)."""

from __future__ import annotations


def check_image_tree(plan) -> None:
    """Before anything runs: ``--root`` must hold the images the labels were made from (distill.labels.tree), for every
    row whose images a stage reads from the tree (not those ``--images auto`` reads from their shard). A moved
    tree passes; another tree is refused in one line naming it."""
    req = plan.request
    if req.images == "shard" or req.schedule == "ft3d":
        return
    from distill.labels.tree import check_tree

    wanted: dict[str, set[str]] = {}
    for stage in plan.items:
        for item in stage:
            wanted.setdefault(item.store, set()).add(item.sample_id)
    for role, ids in sorted(wanted.items()):
        path = req.labels if role == "proxy" else req.gt_labels
        store = plan.stores[role]
        rows = [r for r in store.table(status="ok").to_pylist() if r["sample_id"] in ids]
        if req.images == "auto":
            rows = _without_stored_images(store, rows)
        check_tree(rows, req.root, path)


def _without_stored_images(store, rows: list[dict]) -> list[dict]:
    """The rows whose shard holds no input images (one sample looked at per shard: a shard is written whole)."""
    stored: dict[str, bool] = {}
    for r in rows:
        if r["shard"] not in stored:
            stored[r["shard"]] = store.has_images(r["sample_id"])
    return [r for r in rows if not stored[r["shard"]]]
