"""The live fight server and its browser client (``docs/live.md``; the ``[web]`` extra).

:mod:`~gfnn.web.protocol` validates the WebSocket messages (no aiohttp),
:mod:`~gfnn.web.server` paces a :class:`gfnn.interaction.live.LiveFight` per connection and
serves ``static/`` (three.js, WebXR or mouse), :mod:`~gfnn.web.viewer` plays BVH files and
sword takes in the same client, :mod:`~gfnn.web.cli` is ``gfnn serve`` and ``gfnn view``.
Nothing in the library imports this package.
"""
