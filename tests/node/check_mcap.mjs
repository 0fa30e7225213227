// Checks a diffbot-mj MCAP log as Foxglove's own JavaScript libraries read it.
//
//   node check_mcap.mjs run.mcap        -> prints a JSON summary; exit 1 with a message on the first problem
//
// 1. McapIndexedReader (what Foxglove uses for local files) opens it, with @mcap/support's zstd.
// 2. Every message, in file order (McapStreamReader) and in log-time order (the indexed reader),
//    is decoded with protobufjs from the FileDescriptorSet embedded in its channel's schema.
// 3. Per-channel and total counts equal the Statistics record; both passes see the same counts.
// 4. Every foxglove.* message, converted to the JSON form (Timestamp {sec, nsec}), validates
//    against Foxglove's JSON schema from @foxglove/schemas, made strict: no unknown and no
//    missing fields.
// 5. Every TF child frame and every SceneEntity frame reaches "world"; log times never
//    decrease in file order; publish time = log time; numeric messages (diffbot_mj.*: one
//    submessage per group, e.g. /mujoco/state.current_A.i_L) have every group present and
//    every leaf a number (NaN and inf are counted per topic in the summary, not refused:
//    MuJoCo's friction demand is inf where a contact carries no load); the summary lists
//    every topic's leaf message paths ("paths"), as Foxglove's plot panel names them.
import { open, readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";
import protobuf from "protobufjs";
import "protobufjs/ext/descriptor.js";
import Ajv from "ajv";
import foxgloveJsonSchemas from "@foxglove/schemas/jsonschema.js";

const WORLD = "world";

function fail(msg) {
  console.error(`check_mcap: ${msg}`);
  process.exit(1);
}

// ---- Foxglove JSON schemas, strict ------------------------------------------------------
function strictify(schema) {
  if (Array.isArray(schema)) return schema.map(strictify);
  if (schema === null || typeof schema !== "object") return schema;
  const out = {};
  for (const [k, v] of Object.entries(schema)) out[k] = strictify(v);
  if (out.type === "object" && out.properties) {
    out.additionalProperties = false;
    out.required = Object.keys(out.properties);
  }
  return out;
}
const ajv = new Ajv({ strict: false, allErrors: false });
const validators = new Map();
function validatorFor(schemaName) {
  if (!validators.has(schemaName)) {
    const short = schemaName.replace(/^foxglove\./, "");
    const js = foxgloveJsonSchemas[short];
    if (!js) fail(`no JSON schema for ${schemaName} in @foxglove/schemas`);
    if (js.title !== schemaName) fail(`JSON schema title ${js.title} != ${schemaName}`);
    validators.set(schemaName, ajv.compile(strictify(js)));
  }
  return validators.get(schemaName);
}

// protobuf message -> the JSON form of Foxglove's schemas (time as {sec, nsec}, enums as numbers)
function toJsonForm(type, obj) {
  const out = {};
  for (const field of type.fieldsArray) {
    const name = field.name;
    let v = obj[name];
    const rt = field.resolvedType;
    const conv = (x) => {
      if (rt instanceof protobuf.Type) {
        if (rt.fullName === ".google.protobuf.Timestamp" || rt.fullName === ".google.protobuf.Duration") {
          return { sec: Number(x.seconds ?? 0), nsec: Number(x.nanos ?? 0) };
        }
        return toJsonForm(rt, x);
      }
      return x;
    };
    if (field.repeated) v = (v ?? []).map(conv);
    else if (rt instanceof protobuf.Type) v = conv(v ?? rt.toObject(rt.create(), OBJ)); // unset = defaults
    out[name] = v;
  }
  return out;
}

// ---- decoding from the schema embedded in the file ---------------------------------------
const types = new Map(); // schema id -> protobuf.Type
function typeFor(schema) {
  if (!types.has(schema.id)) {
    if (schema.encoding !== "protobuf") fail(`schema ${schema.name}: encoding ${schema.encoding}, want protobuf`);
    const root = protobuf.Root.fromDescriptor(schema.data, { keepCase: true });
    const type = root.lookupType(schema.name);
    type.root.resolveAll();
    types.set(schema.id, type);
  }
  return types.get(schema.id);
}
const OBJ = { longs: Number, enums: Number, bytes: String, defaults: true, arrays: true, objects: true };

function resolves(frame, parents) {
  const seen = new Set();
  while (frame !== WORLD) {
    if (seen.has(frame) || !parents.has(frame)) return false;
    seen.add(frame);
    frame = parents.get(frame);
  }
  return true;
}

async function main(path) {
  if (!path) fail("usage: node check_mcap.mjs FILE.mcap");
  const decompressHandlers = await loadDecompressHandlers();

  // ---- pass 1: file order, every record --------------------------------------------------
  const bytes = await readFile(path);
  const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  stream.append(bytes);
  const schemas = new Map();
  const channels = new Map();
  const counts1 = new Map();
  const parents = new Map();
  const sceneFrames = new Set();
  const validated = new Map();
  let lastT = -1n;
  let footer = false;
  let numericValues = 0;
  const nonFinite = {}; // topic -> count of NaN / inf values (allowed: e.g. friction demand at zero load)
  const paths = {}; // topic -> the message paths of its numbers ("/mujoco/state.current_A.i_L", ...)
  // every leaf of a numeric message: a number; every submessage (group): present
  const numericLeaves = (type, obj, prefix, topic, where, out) => {
    for (const f of type.fieldsArray) {
      const path = `${prefix}.${f.name}`;
      if (f.resolvedType instanceof protobuf.Type) {
        if (obj[f.name] == null) fail(`${where}: group ${path} is missing`);
        numericLeaves(f.resolvedType, obj[f.name], path, topic, where, out);
      } else {
        if (typeof obj[f.name] !== "number") fail(`${where}: field ${path} = ${obj[f.name]} is not a number`);
        if (!Number.isFinite(obj[f.name])) nonFinite[topic] = (nonFinite[topic] ?? 0) + 1;
        numericValues++;
        out.push(path);
      }
    }
    return out;
  };
  for (let rec; (rec = stream.nextRecord()); ) {
    if (rec.type === "Schema") schemas.set(rec.id, rec);
    else if (rec.type === "Channel") channels.set(rec.id, rec);
    else if (rec.type === "Footer") footer = true;
    else if (rec.type === "Message") {
      const ch = channels.get(rec.channelId);
      if (!ch) fail(`message on unknown channel ${rec.channelId}`);
      if (rec.logTime < lastT) fail(`log time decreases in file order: ${rec.logTime} after ${lastT} (${ch.topic})`);
      if (rec.publishTime !== rec.logTime) fail(`${ch.topic}: publish time != log time`);
      lastT = rec.logTime;
      const schema = schemas.get(ch.schemaId);
      if (!schema) fail(`${ch.topic}: schema ${ch.schemaId} not seen before its message`);
      const type = typeFor(schema);
      let msg;
      try {
        msg = type.decode(rec.data);
      } catch (e) {
        fail(`${ch.topic} @ ${rec.logTime}: does not decode as ${schema.name}: ${e.message}`);
      }
      const obj = type.toObject(msg, OBJ);
      if (schema.name.startsWith("foxglove.")) {
        const validate = validatorFor(schema.name);
        const form = toJsonForm(type, obj);
        if (!validate(form)) {
          fail(`${ch.topic} @ ${rec.logTime}: not a valid ${schema.name}: ${ajv.errorsText(validate.errors)}`);
        }
        validated.set(schema.name, (validated.get(schema.name) ?? 0) + 1);
        if (schema.name === "foxglove.FrameTransforms") {
          for (const tf of obj.transforms) {
            const prev = parents.get(tf.child_frame_id);
            if (prev !== undefined && prev !== tf.parent_frame_id) fail(`frame ${tf.child_frame_id} changes parent`);
            parents.set(tf.child_frame_id, tf.parent_frame_id);
          }
        } else if (schema.name === "foxglove.SceneUpdate") {
          for (const e of obj.entities) sceneFrames.add(e.frame_id);
        }
      } else if (schema.name.startsWith("diffbot_mj.")) {
        const leaves = numericLeaves(type, obj, ch.topic, ch.topic, `${ch.topic} @ ${rec.logTime}`, []);
        if (!(ch.topic in paths)) paths[ch.topic] = leaves;
      } else {
        fail(`${ch.topic}: unexpected schema ${schema.name}`);
      }
      counts1.set(ch.id, (counts1.get(ch.id) ?? 0) + 1);
    }
  }
  if (!footer) fail("no footer: the file is not finished");
  if (!stream.done()) fail("bytes after the closing magic");

  // ---- pass 2: as Foxglove opens it (indexed) --------------------------------------------
  const fh = await open(path, "r");
  try {
    const reader = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(fh), decompressHandlers });
    const st = reader.statistics;
    if (!st) fail("no Statistics record");
    const counts2 = new Map();
    let prev = -1n;
    for await (const m of reader.readMessages()) {
      if (m.logTime < prev) fail("indexed reader: log times decrease");
      prev = m.logTime;
      counts2.set(m.channelId, (counts2.get(m.channelId) ?? 0) + 1);
    }
    let total = 0;
    for (const [id, ch] of channels) {
      const want = Number(st.channelMessageCounts.get(id) ?? 0n);
      const a = counts1.get(id) ?? 0;
      const b = counts2.get(id) ?? 0;
      if (a !== want || b !== want) fail(`${ch.topic}: statistics say ${want} messages, file order ${a}, indexed ${b}`);
      total += a;
    }
    if (Number(st.messageCount) !== total) fail(`statistics messageCount ${st.messageCount} != ${total}`);
    if (Number(st.chunkCount) !== reader.chunkIndexes.length) fail("chunk count != chunk indexes");
    for (const ci of reader.chunkIndexes) {
      if (ci.compression !== "zstd") fail(`chunk at ${ci.chunkStartOffset}: compression ${ci.compression}`);
    }
    const badTf = [...parents.keys()].filter((f) => !resolves(f, parents));
    if (badTf.length) fail(`TF frames not reaching ${WORLD}: ${badTf.join(", ")}`);
    const badScene = [...sceneFrames].filter((f) => f !== WORLD && !resolves(f, parents));
    if (badScene.length) fail(`scene entity frames not reaching ${WORLD}: ${badScene.join(", ")}`);
    const metadata = [...reader.metadataIndexes].map((m) => m.name);
    console.log(JSON.stringify({
      ok: true, messages: total, chunks: reader.chunkIndexes.length, channels: channels.size,
      schemas: [...schemas.values()].map((s) => s.name), validated: Object.fromEntries(validated),
      numericValues, nonFinite, paths, frames: [...parents.keys()].sort(), metadata,
      attachments: reader.attachmentIndexes.map((a) => a.name),
    }, null, 1));
  } finally {
    await fh.close();
  }
}

main(process.argv[2]).catch((e) => fail(e.stack ?? String(e)));
