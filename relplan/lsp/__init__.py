"""The language server for `.rules` files (`relplan lsp`; needs the `lsp` extra).

:mod:`relplan.lsp.index` (declarations and uses) and :mod:`relplan.lsp.explain` (a code's
documentation) are plain Python; :mod:`relplan.lsp.diagnostics`, :mod:`~relplan.lsp.hover`,
:mod:`~relplan.lsp.complete`, :mod:`~relplan.lsp.outline` and :mod:`~relplan.lsp.positions`
turn them into LSP messages; :mod:`relplan.lsp.server` is the pygls server.
"""
