import { describe, expect, it } from "vitest";
import { apiUrl, encodingFromSearch, tokenFromSearch, wsUrl, type PageLocation } from "./urls";

const at = (href: string): PageLocation => {
  const u = new URL(href);
  return { protocol: u.protocol, host: u.host, pathname: u.pathname, search: u.search };
};

describe("token and URLs", () => {
  it("reads the token of the page URL, none when absent or empty", () => {
    expect(tokenFromSearch("?token=abc-_123")).toBe("abc-_123");
    expect(tokenFromSearch("?x=1&token=a%2Bb%3D")).toBe("a+b=");
    expect(tokenFromSearch("")).toBeNull();
    expect(tokenFromSearch("?token=")).toBeNull();
  });

  it("passes the token on to the API and the WebSocket, encoded", () => {
    const loc = at("http://10.0.0.5:8080/?token=a+b");
    const token = tokenFromSearch(loc.search);
    expect(token).toBe("a b"); // '+' in a query is a space
    expect(apiUrl(loc, "robot", "a+b/=")).toBe("http://10.0.0.5:8080/api/robot?token=a%2Bb%2F%3D");
    expect(wsUrl(loc, "a+b/=")).toBe("ws://10.0.0.5:8080/ws?token=a%2Bb%2F%3D");
  });

  it("has no query without a token; wss under https; paths relative to the page's directory", () => {
    expect(apiUrl(at("http://127.0.0.1:8080/"), "frame", null)).toBe("http://127.0.0.1:8080/api/frame");
    expect(wsUrl(at("http://127.0.0.1:8080/index.html"), null)).toBe("ws://127.0.0.1:8080/ws");
    expect(wsUrl(at("https://lab.example/snake/"), "t")).toBe("wss://lab.example/snake/ws?token=t");
    expect(apiUrl(at("https://lab.example/snake/index.html"), "robot", null)).toBe("https://lab.example/snake/api/robot");
  });

  it("asks for binary frames unless the page says ?encoding=json", () => {
    expect(encodingFromSearch("")).toBe("binary");
    expect(encodingFromSearch("?encoding=json&token=t")).toBe("json");
    expect(encodingFromSearch("?encoding=xml")).toBe("binary");
    expect(wsUrl(at("http://127.0.0.1:8080/"), null, "binary")).toBe("ws://127.0.0.1:8080/ws?encoding=binary");
    expect(wsUrl(at("http://127.0.0.1:8080/"), "a+b", "json")).toBe("ws://127.0.0.1:8080/ws?encoding=json&token=a%2Bb");
  });
});
