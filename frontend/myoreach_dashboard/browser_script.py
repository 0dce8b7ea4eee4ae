"""A small browser-side script: arrow keys steer, the log-in password is masked.

viser 1.1 forwards no keyboard events to Python and its text input has no password mode.
Its HTML element (``gui.add_html``) renders the content with React's
``dangerouslySetInnerHTML``: a ``<script>`` tag put there never runs, but the inline event
handlers of the inserted elements do. So the script is the ``onerror`` handler of a hidden
``<img>`` whose source is an empty ``data:`` URL (it fails to load at once and runs the
handler once per inserted element). It installs itself once per page (``window`` flag; the
page outlives log-outs and ``gui.reset()``), and each run adds the password fields of the
element that ran it.

Arrow keys (steering only while the manual steering buttons are on screen, i.e. the Session
tab is shown; a key typed into a text field, number field or dropdown is left to the field,
and keys with Ctrl/Alt/Meta to the browser):

- ArrowUp / Right / Down / Left hold 1 forward / 3 right / 5 back / 7 left, two held arrows a
  diagonal (Up+Right = 2, Down+Right = 4, Down+Left = 6, Up+Left = 8). Each change clicks the
  matching on-screen button (found by its label, :data:`STEER_OPTIONS`), so the key goes the
  same way as a click: Python's ``on_click`` → ``SessionRunner.set_manual_intent``.
- Releasing the last held arrow, Space, or the window losing focus (a key-up that would
  never arrive) clicks "0 rest": the cursor moves only while a key is held.
- A consumed key is stopped in the capture phase, so the 3D view's own arrow-key camera
  moves do not fire meanwhile; on other tabs the arrows move the camera as before.

Limits: it is a client-side convenience on top of the buttons, not a control channel of its
own: the intent still travels as a button click, and the station's own deadline and safety
rules apply. A browser that blocks inline handlers (a Content-Security-Policy without
``'unsafe-inline'``) gets neither feature; the buttons and the plain text field still work.
The password is masked on screen only: viser sends each keystroke of a text field to the
server, as it does for every field (the dashboard listens on 127.0.0.1 unless configured).
"""

from __future__ import annotations

import html
import json
from collections.abc import Sequence

import viser

from myoreach_dashboard.session_panel import STEER_OPTIONS

#: Order of the script's (empty, invisible) element in a panel: after everything else.
SCRIPT_ORDER = 10_000.0

_SCRIPT = """(function (el) {
  var M = window.__myoreach;
  if (!M) {
    M = window.__myoreach = {
      labels: LABELS, pressed: new Set(), consumed: new Set(), masked: new Set()
    };
    var DIRS = {ArrowUp: [0, 1], ArrowDown: [0, -1], ArrowLeft: [-1, 0], ArrowRight: [1, 0]};
    var CLASS = {"0,0": 0, "0,1": 1, "1,1": 2, "1,0": 3, "1,-1": 4,
                 "0,-1": 5, "-1,-1": 6, "-1,0": 7, "-1,1": 8};
    var typing = function (t) {
      if (!t || !t.tagName) return false;
      var tag = t.tagName;
      return tag === "INPUT" || tag === "TEXTAREA" || tag === "SELECT" || t.isContentEditable;
    };
    var button = function (k) {
      var bs = document.querySelectorAll("button");
      for (var i = 0; i < bs.length; i++) {
        if (bs[i].textContent.trim() === M.labels[k] && bs[i].offsetParent !== null) return bs[i];
      }
      return null;
    };
    var steer = function () {
      var dx = 0, dy = 0;
      M.pressed.forEach(function (k) { dx += DIRS[k][0]; dy += DIRS[k][1]; });
      var b = button(CLASS[dx + "," + dy]);
      if (b) b.click();
    };
    window.addEventListener("keydown", function (e) {
      var arrow = e.key in DIRS, space = e.key === " ";
      if ((!arrow && !space) || e.ctrlKey || e.altKey || e.metaKey || typing(e.target)) return;
      if (!button(0)) return;  // the steering buttons are not on screen
      e.preventDefault();
      e.stopImmediatePropagation();
      M.consumed.add(e.key);
      if (e.repeat) return;
      if (space) M.pressed.clear(); else M.pressed.add(e.key);
      steer();
    }, true);
    window.addEventListener("keyup", function (e) {
      if (!M.consumed.has(e.key)) return;
      M.consumed.delete(e.key);
      e.preventDefault();
      e.stopImmediatePropagation();
      if (e.key in DIRS && M.pressed.delete(e.key)) steer();
    }, true);
    window.addEventListener("blur", function () {
      M.consumed.clear();
      if (M.pressed.size) { M.pressed.clear(); steer(); }
    });
    M.mask = function () {
      M.masked.forEach(function (id) {
        var found = document.evaluate(
          "//label[@for='" + id + "']/following::input[1]", document, null,
          XPathResult.FIRST_ORDERED_NODE_TYPE, null
        ).singleNodeValue;
        if (found && found.type !== "password") {
          found.type = "password";
          found.autocomplete = "current-password";
        }
      });
    };
    new MutationObserver(M.mask).observe(document.body, {
      childList: true, subtree: true, attributes: true, attributeFilter: ["type"]
    });
  }
  JSON.parse(el.getAttribute("data-masked") || "[]").forEach(function (id) {
    M.masked.add(id);
  });
  M.mask();
})(this);"""


#: The ``onerror`` handler: the same text on every page and for every element (the ids to
#: mask travel in the element's ``data-masked``), so the dashboard's content security
#: policy allows exactly it, by its hash (:mod:`myoreach_dashboard.page_security`).
HANDLER: str = _SCRIPT.replace("LABELS", json.dumps(list(STEER_OPTIONS)))


def browser_script_html(password_ids: Sequence[str] = ()) -> str:
    """The HTML element that runs the script; ``password_ids`` are the uuids of the text
    inputs to mask (the ``for`` of their GUI labels)."""
    masked = html.escape(json.dumps(list(password_ids)))
    return (f'<img src="data:," alt="" style="display:none" data-masked="{masked}" '
            f'onerror="{html.escape(HANDLER)}">')  # fmt: skip


def install_browser_script(
    gui: viser.GuiApi, password: viser.GuiTextHandle | Sequence[viser.GuiTextHandle] = ()
) -> viser.GuiHtmlHandle:
    """Add the script to ``gui`` (arrow keys; the ``password`` field(s) shown masked, kept so
    by a MutationObserver across React re-renders). Safe to add to every view of a page."""
    fields = (password,) if isinstance(password, viser.GuiTextHandle) else tuple(password)
    # the uuid is the `for` of the field's label; viser exposes it only on `_impl`
    return gui.add_html(browser_script_html([f._impl.uuid for f in fields]), order=SCRIPT_ORDER)
