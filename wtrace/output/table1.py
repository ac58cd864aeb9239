"""Table 1's files: the Markdown table, the CSV, the coherence maps and the thesis-style figures (:mod:`wtrace.study.table1` computes them)."""

from __future__ import annotations

import csv
import warnings
from io import StringIO
from pathlib import Path

from ..study.table1 import Row, markdown
from .files import safe_stem, write_text
from .gl import PictureScaled, RenderingUnavailable
from .io import write_coherence
from .outdir import staged

__all__ = ["write", "write_figures", "figure_titles"]


def write(rows: list[Row], out: Path, *, figures: bool = True) -> list[Path]:
    """Write Table 1's files into ``out``, all of them or none.

    ``table1.md``, ``table1.csv`` (columns in docs/formats.md), per map
    ``<scene>_<order>.npz`` and ``.png``, and with ``figures`` the thesis-style
    figures: ``<scene>_table1.png`` (scanline and Hilbert side by side, with
    counts) per scene and ``table1_grid.png`` (all scenes).  PNGs are skipped
    with a warning where off-screen rendering is unavailable.  The files are
    written aside and moved in together (:func:`wtrace.output.outdir.staged`): an
    interrupted or failed write leaves ``out`` as it was, never the new CSV
    beside an older run's maps.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ValueError
        Two scenes of ``rows`` would write the same file names.
    """
    stems = [safe_stem(r.scene) for r in rows]
    twice = sorted({s for s in stems if stems.count(s) > 1})
    if twice:
        raise ValueError(f"two Table 1 scenes have the same name ({', '.join(twice)}): their files would overwrite "
                         "each other; give them distinct names")
    pictures = [f"{safe_stem(m.scene)}_{safe_stem(m.order)}.png" for r in rows for m in r.maps.values()]
    pictures += [f"{stem}_table1.png" for stem in stems] + ["table1_grid.png"]
    with staged(out, "Table 1", replaces=pictures) as st:  # an earlier table's pictures go if these are not drawn
        written = _write_files(rows, st.dir, figures)
    return [st.final(p) for p in written]


def _write_files(rows: list[Row], out: Path, figures: bool) -> list[Path]:
    """Table 1's files in ``out`` (the staging folder of :func:`write`)."""
    written = [write_text(out / "table1.md", markdown(rows) + "\n")]
    dicts = [r.as_dict() for r in rows]
    keys = list(dict.fromkeys(k for d in dicts for k in d))
    buf = StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    w.writerows(dicts)
    written.append(write_text(out / "table1.csv", buf.getvalue()))
    png = True
    for r in rows:
        for res in r.maps.values():
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                written += write_coherence(res, out, camera=r.camera, png=png)
            for note in caught:
                warnings.warn(note.message, stacklevel=3)
                if not issubclass(note.category, PictureScaled):  # no off-screen rendering: stop trying PNGs
                    png = False
    if figures and png:
        try:
            written += write_figures(rows, out)
        except RenderingUnavailable as e:  # pragma: no cover - probed above
            warnings.warn(f"Table 1 figures skipped: {e}", stacklevel=3)
        except (ValueError, RuntimeError, MemoryError) as e:  # the maps and the tables are kept
            warnings.warn(f"Table 1 figures not drawn ({' '.join(str(e).split()) or type(e).__name__})", stacklevel=3)
    return written


def figure_titles(row: Row) -> list[str]:
    """Titles of one scene's pair of maps: ``scene · order · count/pixels (pct%)``."""
    return [f"{row.scene} · {o} · {row.maps[o].count}/{row.pixels} ({100.0 * row.maps[o].count / row.pixels:.1f}%)"
            for o in ("scanline", "hilbert")]


def write_figures(rows: list[Row], out: Path) -> list[Path]:
    """The thesis-style figures: ``<scene>_table1.png`` per scene and ``table1_grid.png``.

    Each row shows the scene's scanline and Hilbert coherence maps side by
    side, titled with their counts, above the colour legend.
    """
    from .viz import coherence_grid

    out = Path(out)
    written = []
    pairs = [r for r in rows if {"scanline", "hilbert"} <= set(r.maps)]
    for r in pairs:
        path = out / f"{safe_stem(r.scene)}_table1.png"
        coherence_grid([[r.maps["scanline"], r.maps["hilbert"]]], titles=[figure_titles(r)], screenshot=path).close()
        written.append(path)
    if pairs:
        path = out / "table1_grid.png"
        coherence_grid([[r.maps["scanline"], r.maps["hilbert"]] for r in pairs],
                       titles=[figure_titles(r) for r in pairs], screenshot=path).close()
        written.append(path)
    return written
