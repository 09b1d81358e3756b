;;; check.el --- a scripted Emacs session for tests/test_editor_emacs.py -*- lexical-binding: t -*-
;; emacs --batch -l relplan.el -l check.el FILE: open FILE in relplan-rules-mode with
;; eglot, wait for the server's diagnostics, write them to $RELPLAN_EMACS_OUT, one a line
;; as LINE:COLUMN<TAB>TEXT. In batch mode flymake does not always run its backends, so
;; eglot's own list of the published diagnostics is read when flymake has none.

(defun relplan-check--diagnostics ()
  (or (and (bound-and-true-p flymake-mode) (flymake-diagnostics))
      (let ((d (bound-and-true-p eglot--diagnostics)))
        (if (and d (not (listp d))) (list d) d))))

(let* ((file (car (last command-line-args)))
       (out (getenv "RELPLAN_EMACS_OUT"))
       (cmd (getenv "RELPLAN_EMACS_CMD")))
  (when cmd (setq relplan-lsp-command (split-string cmd "\t")))
  (find-file file)
  (run-hooks 'post-command-hook)  ; eglot-ensure connects from the command loop
  (let ((deadline (+ (float-time) 90)))
    (while (and (< (float-time) deadline) (not (relplan-check--diagnostics)))
      (accept-process-output nil 0.2)
      (run-hooks 'post-command-hook)))
  (let ((diags (relplan-check--diagnostics)))
    (with-temp-file out
      (dolist (d diags)
        (let ((beg (flymake-diagnostic-beg d)))
          (insert (format "%d:%d\t%s\n"
                          (with-current-buffer (find-buffer-visiting file)
                            (line-number-at-pos beg))
                          (with-current-buffer (find-buffer-visiting file)
                            (save-excursion (goto-char beg) (current-column)))
                          (replace-regexp-in-string
                           "\n" " " (flymake-diagnostic-text d)))))))))
(kill-emacs 0)
