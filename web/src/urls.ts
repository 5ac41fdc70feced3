// The page's access token and the URLs of the API and the WebSocket.
// `snakesense run --host ...` prints http://HOST:PORT/?token=...; the page passes the token on
// to /api (query parameter) and /ws (query parameter: browsers cannot set headers on a WebSocket).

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

/** ws(s)://host/.../ws[?token=...]: wss when the page came over https. */
export function wsUrl(loc: PageLocation, token: string | null): string {
  const scheme = loc.protocol === "https:" ? "wss:" : "ws:";
  return withToken(`${scheme}//${loc.host}${baseDir(loc.pathname)}ws`, token);
}
