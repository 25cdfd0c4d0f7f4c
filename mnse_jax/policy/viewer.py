"""Interactive HTML pages of a rollout: Brax's three.js viewer (`brax.io.html`) for the physics envs, a small
self-contained canvas player for the toy envs.

Brax's page loads its scripts (three.js, lil-gui, pako and Brax's viewer) from public CDNs, so it needs a connection
when it is opened, unless `libs` names a folder holding local copies: then every script is inlined into the page
(import-map entries as data: URLs) and the page works offline. The folder holds `three.module.js`,
`OrbitControls.js`, `lil-gui.esm.js` and `pako.min.js` (the npm packages three@0.150.1, lil-gui@0.18.0 and
pako@2.1.0 that Brax's page names); Brax's own viewer scripts come from the installed brax package.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from mnse_jax.policy.rollout import Episodes

LIB_FILES = ("three.module.js", "OrbitControls.js", "lil-gui.esm.js", "pako.min.js")


def brax_page(env: Any, episodes: Episodes, libs: Path | None = None) -> str | None:
    """Brax's viewer page of every episode in turn; None where the env is not a Brax system (Meta-World)."""
    from mnse_jax.envs import traced

    sys = getattr(traced(env).env, "sys", None)
    if sys is None or "x_pos" not in episodes.states:
        return None
    pos, rot = episodes.states["x_pos"], episodes.states["x_rot"]
    frames = [(pos[t, i], rot[t, i]) for i in range(pos.shape[1]) for t in range(int(episodes.lengths[i]) + 1)]
    return brax_html(sys, frames, libs)


def brax_html(sys: Any, frames: list[tuple[np.ndarray, np.ndarray]], libs: Path | None = None) -> str:
    """Brax's viewer page of a Brax system moving through `frames`: (body positions, quaternions) of its links."""
    from brax.base import Transform
    from brax.io import html

    states = [SimpleNamespace(x=Transform(pos=pos, rot=rot)) for pos, rot in frames]
    page = html.render(sys, states, height="100vh", colab=False)
    return page if libs is None else inline_scripts(page, libs)


def _data_url(text: str) -> str:
    return "data:text/javascript;base64," + base64.b64encode(text.encode()).decode("ascii")


def inline_scripts(page: str, libs: Path) -> str:
    """Brax's page with every script it loads from the web replaced by the copies in `libs` (see the module doc)."""
    import brax

    missing = [f for f in LIB_FILES if not (libs / f).is_file()]
    if missing:
        raise FileNotFoundError(f"libs={str(libs)!r} lacks {', '.join(missing)}; allowed: a folder with {LIB_FILES}")
    read = lambda name: (libs / name).read_text(encoding="utf-8")
    js = Path(brax.__file__).parent / "visualizer" / "js"
    # Brax's modules import each other by relative paths, which a data: URL cannot resolve: bare names instead.
    brax_js = {p.stem: re.sub(r"'\./(\w+)\.js'", r"'brax-\1'", p.read_text()) for p in js.glob("*.js")}
    imports = {
        "three": _data_url(read("three.module.js")),
        "three/addons/controls/OrbitControls.js": _data_url(read("OrbitControls.js")),
        "lilgui": _data_url(read("lil-gui.esm.js")),
        "viewer": _data_url(brax_js["viewer"]),
        **{f"brax-{name}": _data_url(text) for name, text in brax_js.items() if name != "viewer"},
    }
    page = re.sub(r'<script type="importmap">.*?</script>', "", page, flags=re.S)
    page = re.sub(r'<script async src="[^"]*es-module-shims[^"]*"></script>', "", page)
    head = f'<script type="importmap">{json.dumps({"imports": imports})}</script>'
    scripts = f"{head}\n<script>{read('pako.min.js')}</script>"
    return re.sub(r'<script src="[^"]*pako[^"]*"></script>', lambda _: scripts, page)


_TOY_PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:12px}} canvas{{border:1px solid #888;background:#f5f5f0}}</style></head>
<body><div>{title}</div><canvas id="c" width="480" height="480"></canvas><br>
<button id="play">pause</button> <input id="t" type="range" min="0" max="0" value="0" style="width:380px">
<span id="info"></span>
<script>
const D = {data};
const c = document.getElementById('c'), g = c.getContext('2d'), slider = document.getElementById('t');
slider.max = D.frames.length - 1; let playing = true, t = 0;
function px(p) {{ return [240 + p[0] * 109, 240 - p[1] * 109]; }}
function draw() {{
  const f = D.frames[t]; g.clearRect(0, 0, 480, 480);
  if (D.kind === 'pointmass') {{
    g.strokeStyle = '#555'; g.lineWidth = 2; const a = px([-2, 2]); g.strokeRect(a[0], a[1], 436, 436);
    const q = px(f.goal); g.strokeStyle = '#c22'; g.lineWidth = 3;
    g.beginPath(); g.arc(q[0], q[1], 9, 0, 7); g.stroke();
    g.strokeStyle = '#5a8cdc'; g.lineWidth = 2; g.beginPath();
    for (let s = f.start; s <= t; s++) {{
      const p = px(D.frames[s].pos); s === f.start ? g.moveTo(...p) : g.lineTo(...p);
    }}
    g.stroke(); const p = px(f.pos); g.fillStyle = '#143ca0'; g.beginPath(); g.arc(p[0], p[1], 8, 0, 7); g.fill();
  }} else {{
    g.strokeStyle = '#555'; g.lineWidth = 2; g.beginPath(); g.moveTo(48, 240); g.lineTo(432, 240); g.stroke();
    const x = 48 + (f.s + 1) / 2 * 384; g.fillStyle = '#143ca0'; g.beginPath(); g.arc(x, 240, 10, 0, 7); g.fill();
  }}
  slider.value = t;
  const info = `episode ${{f.episode}}  step ${{f.step}}  return ${{f.ret.toFixed(2)}}`;
  document.getElementById('info').textContent = info;
}}
slider.oninput = () => {{ t = +slider.value; draw(); }};
document.getElementById('play').onclick = (e) => {{
  playing = !playing; e.target.textContent = playing ? 'pause' : 'play';
}};
setInterval(() => {{ if (playing) {{ t = (t + 1) % D.frames.length; draw(); }} }}, 100);
draw();
</script></body></html>
"""


def toy_page(episodes: Episodes, title: str) -> str:
    """A self-contained page (no network) that plays the toy env's episodes on a canvas."""
    states, frames = episodes.states, []
    for i in range(episodes.returns.shape[0]):
        start = len(frames)
        for t in range(int(episodes.lengths[i]) + 1):
            frame: dict[str, Any] = {"episode": i, "step": t, "ret": float(np.sum(episodes.rewards[:t, i]))}
            if "pos" in states:
                frame |= {"pos": states["pos"][t, i].tolist(), "goal": states["goal"][t, i].tolist(), "start": start}
            else:
                frame["s"] = float(states["obs"][t, i, 0])
            frames.append(frame)
    kind = "pointmass" if "pos" in states else "onestep"
    return _TOY_PAGE.format(title=title, data=json.dumps({"kind": kind, "frames": frames}))
