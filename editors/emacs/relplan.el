;;; relplan.el --- relplan .rules files: a major mode and eglot -*- lexical-binding: t -*-
;; Load it from your init file: (load "/path/to/relplan/editors/emacs/relplan.el")
;; Emacs 29 has eglot built in; on Emacs 28 install it (M-x package-install RET eglot,
;; or Debian's elpa-eglot). Set `relplan-lsp-command' to use another command.

(require 'eglot)

(defvar relplan-lsp-command '("relplan" "lsp")
  "The command that starts the relplan language server.")

(defvar relplan-rules-font-lock
  `((,(regexp-opt '("DecisionRule" "Rule" "deadend" "domain" "problem" "include" "types"
                    "objects" "predicates" "activities" "options" "rewards" "start" "goal"
                    "reward") 'symbols) . font-lock-keyword-face)
    ("(\\(?:Terminate[ \t]+\\)?\\([A-Za-z_][A-Za-z0-9_-]*\\)" 1 font-lock-function-name-face)
    (,(regexp-opt '("Terminate" "ANY" "WAIT") 'symbols) . font-lock-builtin-face)
    ;; a random duration after a literal's `=': the family (relplan.lang.durations.FAMILIES)
    (,(concat "=[ \t]*\\(" (regexp-opt '("discrete" "uniform" "exponential")) "\\)[ \t]*(")
     1 font-lock-builtin-face)
    ("\\_<\\(p\\)[ \t]*=[ \t]*\\[" 1 font-lock-keyword-face)
    (":[ \t]*\\([A-Za-z_][A-Za-z0-9_-]*\\)" 1 font-lock-type-face)))

(define-derived-mode relplan-rules-mode prog-mode "Rules"
  "Major mode for relplan .rules files."
  (setq-local comment-start "# ")
  (setq-local comment-start-skip "#+[ \t]*")
  (modify-syntax-entry ?# "<" relplan-rules-mode-syntax-table)
  (modify-syntax-entry ?\n ">" relplan-rules-mode-syntax-table)
  (modify-syntax-entry ?_ "_" relplan-rules-mode-syntax-table)
  (modify-syntax-entry ?- "_" relplan-rules-mode-syntax-table)
  (setq-local font-lock-defaults '(relplan-rules-font-lock)))

(add-to-list 'auto-mode-alist '("\\.rules\\'" . relplan-rules-mode))
(add-to-list 'eglot-server-programs
             `(relplan-rules-mode . ,(lambda (&rest _) relplan-lsp-command)))
(add-hook 'relplan-rules-mode-hook #'eglot-ensure)

(provide 'relplan)
;;; relplan.el ends here
