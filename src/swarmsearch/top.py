"""Reader for the Team Orienteering Problem benchmark format (Chao, Golden & Wasil 1996).

A file holds ``n N``, ``m P`` and ``tmax T`` on its first three lines, then one
``x y score`` line per point. The first point is the start, the last the end, the
distance is euclidean and the speed 1, so ``tmax`` is the budget of every path.

The file maps onto :class:`~swarmsearch.instance.Instance` as: source = the end
point, every UAV starting at the start point, node indices in the file's order.
"""

from __future__ import annotations

from pathlib import Path

from swarmsearch.errors import InvalidInstanceError, SwarmSearchError
from swarmsearch.instance import Instance


def read_top(path: str | Path) -> Instance:
    """Read a TOP benchmark file.

    Parameters
    ----------
    path
        The ``.txt`` file.

    Returns
    -------
    Instance
        Source = last point, ``starts`` = first point for each of the ``m`` paths,
        budgets = ``tmax``, speed 1, the file's scores.
    """
    path = Path(path)
    try:
        lines = [ln.split() for ln in path.read_text(encoding="utf-8").splitlines()]
    except FileNotFoundError:
        raise SwarmSearchError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SwarmSearchError(f"{path}: cannot read: {err}") from None
    lines = [ln for ln in lines if ln]
    header: dict[str, str] = {}
    for row in lines[:3]:
        if len(row) != 2 or row[0] not in ("n", "m", "tmax"):
            raise InvalidInstanceError(
                f"{path}: not a TOP file: the first three lines must be 'n N', 'm P', 'tmax T'"
            )
        header[row[0]] = row[1]
    try:
        n, m, tmax = int(header["n"]), int(header["m"]), float(header["tmax"])
    except (KeyError, ValueError):
        raise InvalidInstanceError(f"{path}: bad TOP header {header}") from None
    points = lines[3:]
    if len(points) != n:
        raise InvalidInstanceError(
            f"{path}: header says n = {n} but the file has {len(points)} points"
        )
    coords, scores = [], []
    for lineno, row in enumerate(points, start=4):
        try:
            x, y, score = (float(v) for v in row)
        except ValueError:
            raise InvalidInstanceError(
                f"{path}: point line {lineno}: expected 'x y score'"
            ) from None
        coords.append([x, y])
        scores.append(score)
    try:
        return Instance(
            coords=coords,
            source=n - 1,
            speed=1.0,
            budgets=[tmax] * m,
            scores=scores,
            starts=[0] * m,
            name=path.stem,
        )
    except InvalidInstanceError as err:
        raise InvalidInstanceError(f"{path}: {err}") from None
