// Starts `relplan lsp` (stdio) for .rules files. The command is the setting
// `relplan.command` (default ["relplan", "lsp"]: relplan on the PATH).
const vscode = require("vscode");
const { LanguageClient, TransportKind } = require("vscode-languageclient/node");

let client;

function activate(context) {
  const [command, ...args] = vscode.workspace
    .getConfiguration("relplan")
    .get("command", ["relplan", "lsp"]);
  const server = { command, args, transport: TransportKind.stdio };
  client = new LanguageClient(
    "relplan",
    "relplan",
    { run: server, debug: server },
    { documentSelector: [{ scheme: "file", language: "rules" }] }
  );
  context.subscriptions.push(client);
  return client.start();
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
