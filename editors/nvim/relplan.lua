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

-- Highlighting (the server sends diagnostics, not tokens): sections and rule kinds,
-- Terminate / ANY / WAIT, numbers, comments, and a random duration's family after a
-- literal's `=` (relplan.lang.durations.FAMILIES) with its `p=[...]`.
local function syntax()
  vim.cmd([[
    syntax clear
    syntax keyword rulesKeyword DecisionRule Rule deadend domain problem include types objects
    syntax keyword rulesKeyword predicates activities options rewards start goal reward
    syntax keyword rulesBuiltin Terminate ANY WAIT
    syntax match rulesNumber /\v<\d+(\.\d*)?([eE][+-]?\d+)?>|\.\d+/
    syntax match rulesFamily /\v\=\s*\zs(discrete|uniform|exponential)\ze\s*\(/
    syntax match rulesProbabilities /\v<p\ze\s*\=\s*\[/
    syntax match rulesComment /#.*$/
    highlight default link rulesKeyword Keyword
    highlight default link rulesBuiltin Special
    highlight default link rulesNumber Number
    highlight default link rulesFamily Function
    highlight default link rulesProbabilities Keyword
    highlight default link rulesComment Comment
  ]])
end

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

-- After the Syntax event: its own handler clears the buffer's syntax and looks for a
-- syntax/rules.vim, which this single-file set-up does not have. In a group of its own:
-- `:syntax on` (run after init files) removes the ungrouped Syntax autocommands.
vim.api.nvim_create_autocmd("Syntax", {
  group = vim.api.nvim_create_augroup("relplan_syntax", { clear = true }),
  pattern = "rules",
  callback = function()
    vim.schedule(syntax)
  end,
})

vim.api.nvim_create_autocmd("FileType", {
  pattern = "rules",
  callback = function(args)
    vim.bo[args.buf].commentstring = "# %s"
    start(args.buf)
  end,
})
