"""The dfcn explorer: a Panel app served by ``panel serve app``.

Modules
-------
state    the scene as a ``param.Parameterized`` (no Panel import), its
         presets (one per figure of the paper) and the controls' ranges
scene    the registry of views (one record each: title, parts, controls,
         explanation, figures, preset), what each part shows, computed with
         the public dfcn API, and the controller that recomputes only the
         visible parts whose inputs changed
figures  the Bokeh figures of each view
work     slow solves in killable child processes: latest input wins, time
         and memory budgets, cancel, progress, ``shutdown()``
url      the scene in the address bar: validated decoding, encoding, the
         history model (discrete changes push, drags replace, Back restores)
views    the Panel widgets and the page layout, built once per session
teach    the teaching content: introduction, illustrations, what to notice
         per view and preset, the paper's figures in full, CSV names/units
server   the server-level guards: Host and Origin allow-lists, the session
         limit, SIGTERM within seconds, settings from the environment
app_hooks  Bokeh's lifecycle hooks that install the guards (loaded by
         ``panel serve app`` before the first session)
main     the entry point (``panel serve app``)
"""
