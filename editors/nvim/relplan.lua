-- relplan .rules in Neovim: the filetype and the language server (`relplan lsp`).
-- Put this file in ~/.config/nvim/plugin/ (or `require` it from init.lua).
-- Set vim.g.relplan_cmd to use another command, e.g. { "/path/to/.venv/bin/relplan", "lsp" }.
if vim.filetype and vim.filetype.add then
  vim.filetype.add({ extension = { rules = "rules" } })
end
-- Neovim 0.7 uses filetype.lua only when asked to: detect the extension here as well.
vim.api.nvim_create_autocmd({ "BufRead", "BufNewFile" }, {
  pattern = "*.rules",
  command = "setfiletype rules",
})

local function start(bufnr)
  local config = {
    name = "relplan",
    cmd = vim.g.relplan_cmd or { "relplan", "lsp" },
    root_dir = vim.fn.fnamemodify(vim.api.nvim_buf_get_name(bufnr), ":p:h"),
  }
  if vim.lsp.start then -- Neovim 0.8 and later
    vim.lsp.start(config, { bufnr = bufnr })
  else -- Neovim 0.7
    local id = vim.lsp.start_client(config)
    if id then
      vim.lsp.buf_attach_client(bufnr, id)
    end
  end
end

vim.api.nvim_create_autocmd("FileType", {
  pattern = "rules",
  callback = function(args)
    vim.bo[args.buf].commentstring = "# %s"
    start(args.buf)
  end,
})
