"""The load bench's keep-alive HTTP/1.1 client (bench/http11.py) against a real socket server.

A small asyncio server on 127.0.0.1 answers canned HTTP/1.1 responses (length-delimited,
chunked, 304 without a body, a close); the client must parse each, reuse its connection
and reconnect after the server closes it.
"""

from __future__ import annotations

import asyncio

from bench.http11 import Connection, HTTPFailure

REPLIES = {
    b"/json": b'HTTP/1.1 200 OK\r\ncontent-length: 11\r\netag: "t1"\r\n\r\n{"a": [1]} ',
    b"/chunked": b"HTTP/1.1 200 OK\r\ntransfer-encoding: chunked\r\n\r\n3\r\nabc\r\n2\r\nde\r\n0\r\n\r\n",
    b"/same": b'HTTP/1.1 304 Not Modified\r\netag: "t1"\r\n\r\n',
    b"/bye": b"HTTP/1.1 200 OK\r\ncontent-length: 2\r\nconnection: close\r\n\r\nok",
}


async def _scenario() -> tuple[list, int, list[bytes]]:
    connections = 0
    seen: list[bytes] = []

    async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        nonlocal connections
        connections += 1
        while True:
            try:
                head = await reader.readuntil(b"\r\n\r\n")
            except asyncio.IncompleteReadError:
                break
            length = 0
            for line in head.split(b"\r\n"):
                if line.lower().startswith(b"content-length:"):
                    length = int(line.split(b":")[1])
            body = await reader.readexactly(length)
            path = head.split(b" ")[1]
            seen.append(head.split(b"\r\n")[0] + b" " + body)
            writer.write(REPLIES[path])
            await writer.drain()
            if path == b"/bye":
                break
        writer.close()

    server = await asyncio.start_server(handle, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    conn = Connection("127.0.0.1", port, timeout_s=5)
    got = []
    for method, path, body in [
        ("GET", "/json", None),
        ("GET", "/chunked", None),
        ("GET", "/same", None),
        ("POST", "/bye", {"k": 1}),
        ("GET", "/json", None),
    ]:
        reply = await conn.request(method, path, json_body=body)
        got.append((reply.status_code, reply.content, reply.headers.get("etag")))
    conn.close()
    server.close()
    await server.wait_closed()
    failing = Connection("127.0.0.1", port, timeout_s=2)
    try:
        await failing.request("GET", "/json")
    except HTTPFailure as exc:
        got.append(("failure", str(exc)))
    return got, connections, seen


def test_http11_client_parses_replies_and_reuses_its_connection() -> None:
    got, connections, seen = asyncio.run(_scenario())
    assert got[0] == (200, b'{"a": [1]} ', '"t1"')
    assert got[1] == (200, b"abcde", None)
    assert got[2] == (304, b"", '"t1"')
    assert got[3] == (200, b"ok", None)
    assert got[4][:2] == (200, b'{"a": [1]} ')
    assert got[5][0] == "failure" and "GET /json" in got[5][1]
    # one connection for the first four requests, a new one after the server closed it
    assert connections == 2
    assert seen[3] == b'POST /bye HTTP/1.1 {"k": 1}'
