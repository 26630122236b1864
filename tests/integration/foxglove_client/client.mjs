// A viewer for motioncard's live-view tests, built on Foxglove's own protocol client
// (@foxglove/ws-protocol's FoxgloveClient over the ws package): connects (retrying until the server is
// up), subscribes to the topics asked for as soon as they are advertised, and prints one JSON line per
// event on stdout until the server closes the connection or the time is up:
//   {"kind":"serverInfo", ...}            the server's hello
//   {"kind":"advertise","channels":[...]} every advertised channel (id, topic, encoding, schemaName, schemaEncoding;
//                                         and the schema as advertised, for a channel that is not JSON)
//   {"kind":"message","topic":T,"timestamp":"NS","data":{...}}    a JSON message, decoded
//   {"kind":"message","topic":T,"timestamp":"NS","base64":"..."}  any other encoding, as received
//   {"kind":"close"}
//
// usage: node client.mjs URL TOPIC[,TOPIC...] [MAX_SECONDS]     (TOPIC "all": every channel)
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
// foxglove-sdk's server speaks "foxglove.sdk.v1", the same protocol as "foxglove.websocket.v1" under a
// new name; FoxgloveClient (since 0.7.5) leaves the name to the socket, so the socket offers both
const SUBPROTOCOLS = ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL];

const [url, topicList, maxSecondsText] = process.argv.slice(2);
if (!url || !topicList) {
  console.error("usage: node client.mjs URL TOPIC[,TOPIC...] [MAX_SECONDS]");
  process.exit(2);
}
const wanted = new Set(topicList.split(","));
const deadline = Date.now() + 1000 * Number(maxSecondsText ?? 120);
const out = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");
// the last line, then exit once stdout (a pipe: written asynchronously) has taken everything
const finish = (obj, code) => process.stdout.write(JSON.stringify(obj) + "\n", () => process.exit(code));
const decoder = new TextDecoder();

function connect() {
  const ws = new WebSocket(url, SUBPROTOCOLS);
  let opened = false;
  const client = new FoxgloveClient({ ws });
  const channels = new Map();    // subscription id -> channel
  client.on("open", () => { opened = true; });
  client.on("serverInfo", (info) => out({ kind: "serverInfo", name: info.name, capabilities: info.capabilities }));
  client.on("advertise", (list) => {
    out({ kind: "advertise", channels: list.map((c) => ({ id: c.id, topic: c.topic, encoding: c.encoding,
      schemaName: c.schemaName, schemaEncoding: c.schemaEncoding ?? null,
      ...(c.encoding === "json" ? {} : { schema: c.schema }) })) });
    for (const c of list) {
      if (wanted.has("all") || wanted.has(c.topic)) {
        channels.set(client.subscribe(c.id), c);
      }
    }
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const c = channels.get(subscriptionId);
    if (!c) return;
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    if (c.encoding === "json") {
      out({ kind: "message", topic: c.topic, timestamp: String(timestamp), data: JSON.parse(decoder.decode(bytes)) });
    } else {
      out({ kind: "message", topic: c.topic, timestamp: String(timestamp), base64: Buffer.from(bytes).toString("base64") });
    }
  });
  client.on("error", () => {});
  client.on("close", () => {
    if (!opened && Date.now() < deadline) {
      setTimeout(connect, 100);      // not up yet: try again
      return;
    }
    finish({ kind: "close" }, 0);
  });
}

setTimeout(() => finish({ kind: "timeout" }, 3), Math.max(0, deadline - Date.now()));
connect();
