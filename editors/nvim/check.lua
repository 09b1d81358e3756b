-- A scripted Neovim session for tests/test_editor_nvim.py: open a .rules file with
-- editors/nvim/relplan.lua loaded, wait for the server's diagnostics, hover the first
-- one, jump to a definition, and write what it saw to $RELPLAN_NVIM_OUT as JSON.
local out = {}
local ok = vim.wait(60000, function() return #vim.diagnostic.get(0) > 0 end, 100)
out.waited = ok
out.diagnostics = {}
for _, d in ipairs(vim.diagnostic.get(0)) do
  table.insert(out.diagnostics, {
    line = d.lnum, col = d.col, end_col = d.end_col, code = d.code or (d.user_data and d.user_data.lsp and d.user_data.lsp.code),
    severity = d.severity, message = d.message,
  })
end
local pos = vim.split(vim.env.RELPLAN_NVIM_HOVER, ":")
local params = {
  textDocument = { uri = vim.uri_from_bufnr(0) },
  position = { line = tonumber(pos[1]), character = tonumber(pos[2]) },
}
local hover = vim.lsp.buf_request_sync(0, "textDocument/hover", params, 20000) or {}
for _, r in pairs(hover) do
  if r.result and r.result.contents then out.hover = r.result.contents.value end
end
local defs = vim.lsp.buf_request_sync(0, "textDocument/definition", params, 20000) or {}
for _, r in pairs(defs) do
  if r.result and r.result[1] then out.definition = r.result[1] end
end
local f = io.open(vim.env.RELPLAN_NVIM_OUT, "w")
f:write(vim.fn.json_encode(out))
f:close()
vim.cmd("qa!")
