"""An LSP client over stdio for the tests: starts `relplan lsp` through its entry point
and talks to it with lsprotocol messages, as an editor does."""

from __future__ import annotations

import asyncio
import shutil
import sys
from pathlib import Path

from lsprotocol import types as T
from pygls.lsp.client import LanguageClient


def server_command() -> list[str]:
    """The installed `relplan` script next to this Python, else `python -m relplan.cli`."""
    exe = Path(sys.executable).with_name("relplan")
    found = str(exe) if exe.exists() else shutil.which("relplan")
    if found:
        return [found, "lsp"]
    return [sys.executable, "-c", "from relplan.cli import main; main()", "lsp"]


class Editor:
    """A minimal editor: opens documents, edits them, waits for their diagnostics."""

    def __init__(self) -> None:
        self.client = LanguageClient("relplan-tests", "1")
        self.diagnostics: dict[str, list[T.PublishDiagnosticsParams]] = {}
        self.arrived = asyncio.Event()
        self.versions: dict[str, int] = {}
        self.stderr = ""

        @self.client.feature(T.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
        def _publish(params: T.PublishDiagnosticsParams) -> None:
            self.diagnostics.setdefault(params.uri, []).append(params)
            self.arrived.set()

    async def start(self, root: Path) -> T.InitializeResult:
        cmd, *args = server_command()
        await self.client.start_io(cmd, *args)
        self._drain = asyncio.create_task(self._read_stderr())
        result = await self.client.initialize_async(
            T.InitializeParams(
                process_id=None,
                root_uri=root.as_uri(),
                capabilities=T.ClientCapabilities(),
            )
        )
        self.client.initialized(T.InitializedParams())
        return result

    async def _read_stderr(self) -> None:
        """Keep the server's stderr drained (a full pipe would block it) and kept."""
        server = self.client._server
        assert server is not None and server.stderr is not None
        while chunk := await server.stderr.read(65536):
            self.stderr += chunk.decode("utf-8", "replace")

    async def stop(self) -> None:
        await asyncio.wait_for(self.client.shutdown_async(None), 10)
        self.client.exit(None)
        await asyncio.wait_for(self.client.stop(), 30)
        await asyncio.wait_for(self._drain, 30)
        assert self.returncode == 0, self.stderr[-2000:]

    @property
    def returncode(self) -> int | None:
        server = self.client._server
        return None if server is None else server.returncode

    def open(self, path: Path, text: str | None = None) -> str:
        uri = path.resolve().as_uri()
        self.versions[uri] = 1
        self.client.text_document_did_open(
            T.DidOpenTextDocumentParams(
                T.TextDocumentItem(
                    uri=uri,
                    language_id="rules",
                    version=1,
                    text=path.read_text() if text is None else text,
                )
            )
        )
        return uri

    def replace(self, uri: str, text: str) -> int:
        self.versions[uri] += 1
        self.client.text_document_did_change(
            T.DidChangeTextDocumentParams(
                text_document=T.VersionedTextDocumentIdentifier(
                    uri=uri, version=self.versions[uri]
                ),
                content_changes=[T.TextDocumentContentChangeWholeDocument(text=text)],
            )
        )
        return self.versions[uri]

    def edit(self, uri: str, start: tuple[int, int], end: tuple[int, int], text: str) -> int:
        self.versions[uri] += 1
        self.client.text_document_did_change(
            T.DidChangeTextDocumentParams(
                text_document=T.VersionedTextDocumentIdentifier(
                    uri=uri, version=self.versions[uri]
                ),
                content_changes=[
                    T.TextDocumentContentChangePartial(
                        range=T.Range(T.Position(*start), T.Position(*end)), text=text
                    )
                ],
            )
        )
        return self.versions[uri]

    async def diagnostics_for(
        self, uri: str, version: int, timeout: float = 10.0
    ) -> list[T.Diagnostic]:
        """The diagnostics the server publishes for ``version`` of a document."""

        async def wait() -> list[T.Diagnostic]:
            while True:
                for p in self.diagnostics.get(uri, []):
                    if p.version == version:
                        return list(p.diagnostics)
                self.arrived.clear()
                await self.arrived.wait()

        return await asyncio.wait_for(wait(), timeout)
