// The page's access token and the URLs of the API and the WebSocket.
// `snakesense run --host ...` prints http://HOST:PORT/?token=...; the page passes the token on
// to /api (query parameter) and /ws (query parameter: browsers cannot set headers on a WebSocket).
// The page asks /ws for binary frames unless its URL says ?encoding=json.

export interface PageLocation {
  protocol: string; // "http:" | "https:"
  host: string; // host[:port]
  pathname: string;
  search: string;
}

/** The token of the page URL (?token=...), or null when there is none. */
export function tokenFromSearch(search: string): string | null {
  const token = new URLSearchParams(search).get("token");
  return token === null || token === "" ? null : token;
}

/** The directory of the page: "/" for "/" and "/index.html", "/viewer/" for "/viewer/index.html". */
function baseDir(pathname: string): string {
  return pathname.endsWith("/") ? pathname : pathname.slice(0, pathname.lastIndexOf("/") + 1) || "/";
}

function withToken(path: string, token: string | null): string {
  return token === null ? path : `${path}${path.includes("?") ? "&" : "?"}token=${encodeURIComponent(token)}`;
}

/** http(s)://host/.../api/<name>[?token=...] relative to the page's directory. */
export function apiUrl(loc: PageLocation, name: string, token: string | null): string {
  return withToken(`${loc.protocol}//${loc.host}${baseDir(loc.pathname)}api/${name}`, token);
}

export type Encoding = "binary" | "json";

/** The /ws frame encoding the page asks for: ?encoding=json in the page URL, else binary (docs/api.md). */
export function encodingFromSearch(search: string): Encoding {
  return new URLSearchParams(search).get("encoding") === "json" ? "json" : "binary";
}

/** ws(s)://host/.../ws[?encoding=...][&token=...]: wss when the page came over https. */
export function wsUrl(loc: PageLocation, token: string | null, encoding?: Encoding): string {
  const scheme = loc.protocol === "https:" ? "wss:" : "ws:";
  return withToken(`${scheme}//${loc.host}${baseDir(loc.pathname)}ws${encoding ? `?encoding=${encoding}` : ""}`, token);
}
