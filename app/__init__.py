"""The dfcn explorer: a Panel app served by ``panel serve app``.

Modules
-------
state   the scene as a ``param.Parameterized`` (no Panel import), its
        presets (one per figure of the paper) and the parameters each view
        depends on
scene   what each view shows, computed from the state with the public dfcn
        API only (no physics here), and the controller that recomputes only
        the visible views whose inputs changed
views   the Bokeh figures, the Panel widgets and the page layout, built once
        per session
main    the entry point (``panel serve app``)
"""
