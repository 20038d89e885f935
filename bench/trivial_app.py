"""The trivial FastAPI endpoint the pose endpoint's throughput is compared against."""

from fastapi import FastAPI

app = FastAPI()


@app.get("/ping")
async def ping() -> dict[str, str]:
    return {"status": "ok"}
