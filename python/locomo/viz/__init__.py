"""See the motion: a browser viewer (`locomo view`) and plots (`locomo plot`) of any results file.

- :func:`load_motion` reads a results file (through :func:`locomo.results.load`) into a :class:`Motion`:
  one or two :class:`Level` s (whole-body, centroidal; ADMM has both) with a common time axis, checked
  against the schema of docs/viewer.md. Bad or foreign files raise :class:`locomo.results.ResultsError`.
- :func:`locomo.viz.scene.write_html` writes a self-contained HTML animation (meshcat's three.js viewer
  and the scene, embedded: it opens from file:// with no server and no network).
- :func:`locomo.viz.plots.write_plots` writes one PNG per figure and a summary sheet (matplotlib).

>>> motion = locomo.viz.load_motion("results/anymal_trot.npz")
>>> locomo.viz.scene.write_html(motion, "results/anymal_trot.html")
>>> locomo.viz.plots.write_plots(motion, "results/plots")
"""
from . import plots, scene  # noqa: F401,E402  (light: their heavy imports are inside the functions)
from .motion import KINDS, Level, Motion, load_motion  # noqa: F401
