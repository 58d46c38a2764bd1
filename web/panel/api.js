// The REST API under /api/v1: one call() for every request, and words for every refusal.

import { num } from "./format.js";

export const API = "/api/v1";

export class ApiError extends Error {
  constructor(status, detail) {
    super(describe(status, detail));
    this.status = status;
    this.detail = detail;
  }
}

/** A request to the API (or, with `base` "", to any path of the server); JSON in and out. */
export async function call(method, path, body, base = API) {
  const init = { method, headers: {}, credentials: "same-origin" };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(base + path, init);
  } catch {
    throw new ApiError(0, "the server did not answer");
  }
  const text = await response.text();
  let data = text;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    // not JSON: keep the text
  }
  if (!response.ok) {
    throw new ApiError(response.status, data && data.detail !== undefined ? data.detail : data);
  }
  return data;
}

const STATUS_WORDS = {
  0: "No answer from the server",
  401: "A valid token is needed",
  403: "Your token does not allow this",
  404: "Not found",
  409: "Not allowed now",
  422: "Refused",
  423: "Take the operator lock first",
  503: "An instrument failed",
  504: "The engine did not answer",
  507: "The data disk is full",
};

/** A refusal in words: the API's own message, the limit (name, value, maximum) or the fields. */
export function describe(status, detail) {
  const head = STATUS_WORDS[status] || `Error ${status}`;
  if (detail === null || detail === undefined || detail === "") return head;
  if (typeof detail === "string") return `${head}: ${detail}`;
  if (Array.isArray(detail)) {
    const fields = detail.map((d) => `${(d.loc || []).filter((p) => p !== "body").join(".")}: ${d.msg}`);
    return `${head}: ${fields.join("; ")}`;
  }
  if (detail.limit !== undefined) {
    return `${head} by the limit "${detail.limit}": ${num(detail.value)} ${detail.unit} exceeds ${num(detail.maximum)} ${detail.unit}`;
  }
  if (detail.message) return `${head}: ${detail.message}${detail.mode ? ` (mode ${detail.mode})` : ""}`;
  return `${head}: ${JSON.stringify(detail)}`;
}
